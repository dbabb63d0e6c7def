/PROG  CALL_REG
/ATTR
OWNER		= MNEDITOR;
COMMENT		= "";
PROG_SIZE	= 812;
CREATE		= DATE 19-05-02  TIME 09:41:10;
MODIFIED	= DATE 19-05-02  TIME 09:44:36;
FILE_NAME	= ;
VERSION		= 0;
LINE_COUNT	= 8;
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
   3:J P[1] R[1:speed]% FINE    ;
   4:  CALL SET_TOOL2    ;
   5:L P[2] R[2:seg time]sec CNT R[3]    ;
   6:J P[3] 20% FINE    ;
   7:L P[4] 50mm/sec FINE    ;
   8:  UTOOL_NUM=1 ;
/POS
P[1]{
   GP1:
	UF : 0, UT : 1,
	J1=    0.000 deg,	J2=    0.000 deg,	J3=    0.000 deg,
	J4=    0.000 deg,	J5=    -90.000 deg,	J6=    0.000 deg
};
P[2]{
   GP1:
	UF : 0, UT : 2,
	J1=    5.000 deg,	J2=    0.000 deg,	J3=    0.000 deg,
	J4=    0.000 deg,	J5=    -90.000 deg,	J6=    0.000 deg
};
P[3]{
   GP1:
	UF : 0, UT : 2,
	J1=    10.000 deg,	J2=    0.000 deg,	J3=    0.000 deg,
	J4=    0.000 deg,	J5=    -90.000 deg,	J6=    0.000 deg
};
P[4]{
   GP1:
	UF : 0, UT : 2,
	J1=    15.000 deg,	J2=    0.000 deg,	J3=    0.000 deg,
	J4=    0.000 deg,	J5=    -90.000 deg,	J6=    0.000 deg
};
/END
