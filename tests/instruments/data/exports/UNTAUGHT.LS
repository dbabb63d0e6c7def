/PROG  UNTAUGHT
/ATTR
OWNER		= MNEDITOR;
COMMENT		= "P2 never taught";
PROG_SIZE	= 812;
CREATE		= DATE 19-05-02  TIME 09:41:10;
MODIFIED	= DATE 19-05-02  TIME 09:44:36;
FILE_NAME	= ;
VERSION		= 0;
LINE_COUNT	= 4;
MEMORY_SIZE	= 1188;
PROTECT		= READ_WRITE;
TCD:  STACK_SIZE	= 0,
      TASK_PRIORITY	= 50,
      TIME_SLICE	= 0,
      BUSY_LAMP_OFF	= 0,
      ABORT_REQUEST	= 0,
      PAUSE_REQUEST	= 0;
DEFAULT_GROUP	= 1,*,*,*,*;
CONTROL_CODE	= 00000000 00000000;
/APPL
/MN
   1:  UFRAME_NUM=0 ;
   2:  UTOOL_NUM=1 ;
   3:J P[1] 10% FINE    ;
   4:J P[2] 10% FINE    ;
/POS
P[1]{
   GP1:
	UF : 0, UT : 1,
	J1=    0.000 deg,	J2=    0.000 deg,	J3=    0.000 deg,
	J4=    0.000 deg,	J5=    -90.000 deg,	J6=    0.000 deg
};
P[2]{
   GP1:
	UF : F, UT : F,		CONFIG : 'N U T, 0, 0, 0',
	X = ********  mm,	Y = ********  mm,	Z = ********  mm,
	W = ******** deg,	P = ******** deg,	R = ******** deg
};
P[3]{
   GP1:
	UF : F, UT : F,
	J1= ******** deg,	J2= ******** deg,	J3= ******** deg,
	J4= ******** deg,	J5= ******** deg,	J6= ******** deg
};
/END
